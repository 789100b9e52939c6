cmake_minimum_required(VERSION 3.8)
project(deder_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# Built from PyPI's ROS wheels (the README's set-up), the interface packages' exported
# <pkg>__rosidl_generator_py targets name the include folders of the machine that built the wheels
# (/opt/python/cp311-cp311/...). Where such a folder does not exist here, point the target at this
# interpreter's headers and numpy's. A colcon build on a full ROS install leaves everything as it is.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
foreach(dep std_msgs builtin_interfaces action_msgs unique_identifier_msgs service_msgs type_description_interfaces)
  find_package(${dep} REQUIRED)
  if(TARGET ${dep}::${dep}__rosidl_generator_py)
    get_target_property(_dirs ${dep}::${dep}__rosidl_generator_py INTERFACE_INCLUDE_DIRECTORIES)
    set(_missing FALSE)
    foreach(_dir IN LISTS _dirs)
      if(NOT EXISTS "${_dir}")
        set(_missing TRUE)
      endif()
    endforeach()
    if(_missing)
      set_target_properties(${dep}::${dep}__rosidl_generator_py PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
    endif()
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Triple.msg"
  "msg/StageLatency.msg"
  "msg/KnowledgeGraph.msg"
  "msg/RationaleSet.msg"
  "msg/PlanInfo.msg"
  "srv/StartEpisode.srv"
  "srv/ReportOutcome.srv"
  "action/RunTask.action"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
