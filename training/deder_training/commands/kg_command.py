"""``deder kg show``: replay ALFWorld text through the embodied KG (U), retrieve the subgraph (V), draw both.

Examples:
  deder kg show --game 0                       # first valid_seen transcript, last step
  deder kg show --game 12 --step 3 --out kg/   # the graph after step 3, PNGs under kg/
  deder kg show --log my_run.txt --all-steps   # every step of a '> command' text log
  deder kg show --game 5 --encoder lexical --delta 0.2 --no-png

Writes kg_step<K>.png (the whole graph, retrieved triples in bold red) and subgraph_step<K>.png (g
alone), and prints the subgraph text exactly as the reasoning-policy receives it.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from deder_training.arg_types import positive_int

DEFAULT_TRANSCRIPTS = Path(
    os.environ.get("DEDER_DATA", Path(__file__).resolve().parents[3].parent / "shared" / "data")
) / "alfworld" / "transcripts" / "valid_seen.jsonl"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``kg show``."""
    p = subparsers.add_parser("kg", help="inspect the embodied knowledge graph (update U, retriever V)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="kg_command", metavar="{show}", required=True)
    show = sub.add_parser("show", help="replay text through U, retrieve with V, render PNGs",
                          description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = show.add_mutually_exclusive_group()
    src.add_argument("--transcript", type=Path, default=DEFAULT_TRANSCRIPTS,
                     help=f"engine transcript JSONL (default {DEFAULT_TRANSCRIPTS}; env DEDER_DATA)")
    src.add_argument("--log", type=Path, help="plain text log: initial observation, then '> command' + observation")
    show.add_argument("--game", type=int, default=0, help="episode index in the transcript file (default 0)")
    when = show.add_mutually_exclusive_group()
    when.add_argument("--step", type=int, help="step to show (0 = initial observation; default: the last)")
    when.add_argument("--all-steps", action="store_true", help="show every step (Fig. A.3-style sequence)")
    show.add_argument("--encoder", choices=("minilm", "lexical"), default="minilm", help="relevance function S")
    show.add_argument("--delta", type=float, help="threshold δ (default: the encoder's, 0.35 minilm / 0.15 lexical)")
    show.add_argument("--top-k", type=positive_int, default=32, help="at most this many retrieved triples (default 32)")
    show.add_argument("--level", choices=("type", "instance"), default="type", help="triple level shown to models")
    show.add_argument("--max-triples", type=positive_int, default=512, help="KG size cap (default 512)")
    show.add_argument("--out", type=Path, default=Path("kg_show"), help="folder for PNGs (default ./kg_show)")
    show.add_argument("--no-png", action="store_true", help="print only, draw nothing")
    show.add_argument("--json", action="store_true", help="print one JSON object per shown step")
    show.set_defaults(func=run_show)


def run_show(args: argparse.Namespace) -> int:
    """Replay, retrieve, print and draw; exit 2 on bad input."""
    from deder_kg_node.graph import EmbodiedKG, KGConfig  # noqa: PLC0415 - keep `deder --help` fast
    from deder_kg_node.replay import load_text_log, load_transcripts, replay  # noqa: PLC0415
    from deder_kg_node.retrieval import candidates, retrieve_with_config  # noqa: PLC0415
    from deder_msgs_py.prompts import format_subgraph  # noqa: PLC0415

    try:
        config = KGConfig(max_triples=args.max_triples, delta=args.delta, top_k=args.top_k,
                          encoder=args.encoder, level=args.level)
        if args.log is not None:
            episode = load_text_log(args.log)
        else:
            episodes = load_transcripts(args.transcript)
            if not 0 <= args.game < len(episodes):
                raise ValueError(f"--game {args.game} out of range: {args.transcript} has {len(episodes)} episodes")
            episode = episodes[args.game]
    except (OSError, ValueError) as err:
        print(f"error: {err}")
        return 2
    last = len(episode.steps) - 1
    step = last if args.step is None else args.step
    if not args.all_steps and not 0 <= step <= last:
        print(f"error: --step {step} out of range 0..{last} for {episode.name}")
        return 2
    if not args.json:
        print(f"episode: {episode.name} ({last + 1} observations)")
    for i, kg, observation, task in replay(episode, EmbodiedKG(config.max_triples)):
        if not (args.all_steps or i == step):
            continue
        g = retrieve_with_config(kg, observation, task, config)
        full = [c.triple for c in candidates(kg, config.level)]
        pngs = [] if args.no_png else _draw(full, g, args.out, i, episode.name)
        if args.json:
            print(json.dumps({"step": i, "task": task, "observation": observation, "triples": len(kg),
                              "retrieved": [list(t) for t in g], "subgraph": format_subgraph(g),
                              "png": [str(p) for p in pngs]}))
            continue
        print(f"\n[step {i}] action: {episode.steps[i][0]}\nobservation: {observation}")
        print(f"graph: {len(kg)} triples ({len(full)} at {config.level} level); retrieved {len(g)}:")
        print(f"  {format_subgraph(g)}")
        for p in pngs:
            print(f"  wrote {p}")
    return 0


def _draw(full: list, g: list, out: Path, step: int, name: str) -> list[Path]:
    from deder_kg_node.render import render_triples  # noqa: PLC0415 - matplotlib only when drawing

    short = name.split("/")[1] if "/" in name else name
    paths = [render_triples(full, out / f"kg_step{step:02d}.png", f"embodied KG, step {step}: {short}", highlight=g)]
    if g:
        paths.append(render_triples(g, out / f"subgraph_step{step:02d}.png", f"retrieved subgraph g, step {step}"))
    return paths
