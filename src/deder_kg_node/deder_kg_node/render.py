"""PNG drawings of the embodied KG and of a retrieved subgraph, in the manner of the paper's Figs. A.2-A.4.

Nodes are coloured by role (agent, task, receptacle, object, state, plan experience); edges carry the
relation as a label. The layout is a fixed column scheme, so the same triples always give the same picture.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Sequence
from pathlib import Path

import networkx as nx

from deder_kg_node.graph import AGENT, ROOM

Triple = tuple[str, str, str]
_COUNT = re.compile(r"^(?P<node>.+) (?P<count>x\d+)$")
_COLUMN = {"plan": 0, "task": 0, "agent": 1, "room": 1, "receptacle": 2, "object": 3, "state": 4}
COLOURS = {
    "agent": "#d62728", "task": "#e6b422", "receptacle": "#ff7f0e", "object": "#1f77b4",
    "state": "#2ca02c", "plan": "#9467bd", "room": "#7f7f7f",
}


def _roles(triples: Sequence[Triple]) -> dict[str, str]:
    """Role of every node, from the relations it takes part in."""
    roles: dict[str, str] = {}
    for s, r, o in triples:
        roles.setdefault(s, "object")
        if r == "Task":
            roles[o] = "task"
        elif r in ("Did", "Failed"):
            roles[o] = "plan"
        elif r == "Is":
            roles[o] = "state"
        elif r in ("In", "On", "Has", "At"):
            roles[o] = "receptacle"
        else:
            roles.setdefault(o, "object")
    for node in roles:
        if node == AGENT:
            roles[node] = "agent"
        elif node == ROOM:
            roles[node] = "room"
    return roles


def triples_to_graph(triples: Sequence[Triple]) -> nx.MultiDiGraph:
    """A MultiDiGraph with one labelled edge per triple; a merged triple's ``xN`` moves onto its edge label."""
    graph = nx.MultiDiGraph()
    for s, r, o in triples:
        match = _COUNT.match(o)
        if match:
            o, r = match["node"], f"{r} {match['count']}"
        if not graph.has_edge(s, o, key=r):
            graph.add_edge(s, o, key=r)
    return graph


def layout(graph: nx.MultiDiGraph, roles: dict[str, str]) -> dict[str, tuple[float, float]]:
    """Columns by role (experience | agent | receptacles | objects | states), rows in first-seen order.

    Objects sit in the row order of their receptacle, so most location edges run straight across.
    """
    order = {v: i for i, v in enumerate(graph.nodes)}
    columns: dict[int, list[str]] = {}
    for v in graph.nodes:
        columns.setdefault(_COLUMN[roles.get(v, "object")], []).append(v)
    pos: dict[str, tuple[float, float]] = {}
    for col in sorted(columns):
        nodes = columns[col]
        if col == _COLUMN["object"]:
            def anchor(v: str) -> tuple[float, int]:
                ys = [pos[o][1] for o in graph.successors(v) if o in pos]
                return (-max(ys) if ys else 1.0, order[v])

            nodes = sorted(nodes, key=anchor)
        n = len(nodes)
        for row, v in enumerate(nodes):
            pos[v] = (float(col), 1.0 - (row + 0.5) / n)
    return pos


def render_triples(
    triples: Sequence[Triple],
    path: str | Path,
    title: str = "",
    highlight: Sequence[Triple] = (),
) -> Path:
    """Draw ``triples`` to a PNG at ``path``; edges in ``highlight`` (e.g. the retrieved g) are drawn bold.

    Raises:
        ValueError: no triples to draw.
    """
    if not triples:
        raise ValueError("nothing to render: the triple list is empty")
    import matplotlib

    matplotlib.use("Agg")  # files only; never needs a display
    import matplotlib.pyplot as plt

    graph = triples_to_graph(triples)
    roles = _roles([(s, r.split()[0], o) for s, o, r in graph.edges(keys=True)])
    tallest = max(sum(1 for v in graph.nodes if _COLUMN[roles.get(v, "object")] == c) for c in range(5))
    fig, ax = plt.subplots(figsize=(14, min(40.0, max(5.0, 0.45 * tallest))), dpi=100)
    pos = layout(graph, roles)
    labels = {v: "\n".join(textwrap.wrap(v, 22)) for v in graph.nodes}
    nx.draw_networkx_nodes(
        graph, pos, ax=ax, node_size=900,
        node_color=[COLOURS.get(roles.get(v, "object"), "#1f77b4") for v in graph.nodes], alpha=0.85,
    )
    nx.draw_networkx_labels(graph, pos, labels=labels, ax=ax, font_size=7)
    bold = set(triples_to_graph(highlight).edges(keys=True)) if highlight else set()
    edges = list(graph.edges(keys=True))
    nx.draw_networkx_edges(
        graph, pos, ax=ax, edgelist=[(s, o) for s, o, _ in edges], arrowsize=10, node_size=900,
        width=[2.5 if e in bold else 0.8 for e in edges],
        edge_color=["#d62728" if e in bold else "#555555" for e in edges],
        connectionstyle="arc3,rad=0.08",
    )
    edge_labels = {}
    for s, o, r in edges:
        edge_labels[(s, o)] = f"{edge_labels[(s, o)]}, {r}" if (s, o) in edge_labels else r
    nx.draw_networkx_edge_labels(graph, pos, edge_labels=edge_labels, ax=ax, font_size=6)
    handles = [plt.Line2D([], [], marker="o", ls="", color=c, label=k) for k, c in COLOURS.items()]
    ax.legend(handles=handles, loc="lower left", fontsize=7, frameon=False)
    ax.set_title(title, fontsize=10)
    ax.axis("off")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
