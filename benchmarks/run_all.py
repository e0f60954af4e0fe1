"""Every benchmark of the project in one command: one JSON file, one markdown table.

    python -m benchmarks.run_all [--quick] [--rounds 3] [--scale-seeds N] [--only bus world …]
                                 [--no-docs]

Each benchmark runs as its own program (``python -m benchmarks.NAME``), ``--rounds`` times; a
figure is the median of its rounds, with the spread (lowest-highest) beside it, the target and
whether it is met, and the load average around its rounds (this machine is shared: read every
figure with its load). Results go to ``benchmarks/results.json`` and ``benchmarks/RESULTS.md``
(the full record, with the scale table), and the summary table into the generated sections of
``benchmarks/README.md`` and the top-level ``README.md`` (between ``<!-- run_all:begin -->`` and
``<!-- run_all:end -->``; everything outside them is written by hand). ``--quick`` runs every
benchmark small (a sanity pass of a few minutes: its figures are not the record).

How each benchmark's output is read is in :mod:`benchmarks.figures`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.figures import BENCHMARKS, Figure, Runner

ROOT = Path(__file__).resolve().parent.parent
HERE = ROOT / "benchmarks"
BEGIN, END = "<!-- run_all:begin -->", "<!-- run_all:end -->"


def run(names: list[str], rounds: int, quick: bool,
        scale_seeds: int | None = None) -> tuple[list[Figure], dict[str, str]]:
    """Run the named benchmarks; their figures, and any extra markdown they produced."""
    figures: list[Figure] = []
    extras: dict[str, str] = {}
    runner = Runner(ROOT, rounds=rounds, quick=quick, scale_seeds=scale_seeds)
    for name in names:
        began = time.monotonic()
        print(f"== {name}", file=sys.stderr, flush=True)
        try:
            got, extra = BENCHMARKS[name](runner)
        except Exception as exc:  # one broken benchmark must not hide the others' figures
            got, extra = [Figure(name, f"{name} failed", None, note=repr(exc)[:300])], ""
        figures += got
        if extra:
            extras[name] = extra
        print(f"   {time.monotonic() - began:.0f} s", file=sys.stderr, flush=True)
    return figures, extras


def markdown(figures: list[Figure], meta: dict[str, Any]) -> str:
    """The summary table."""
    if meta.get("parts"):
        runs = "; ".join(f"{part['date']}, {', '.join(part['benchmarks'])}: {part['rounds']} "
                         f"round(s) per figure"
                         f"{_scale_seeds(part) if 'scale' in part['benchmarks'] else ''}"
                         for part in meta["parts"])
        said = (f"Measured in {len(meta['parts'])} runs on {meta['cpus']} CPUs "
                f"({meta['mode']}): {runs}; load average 1-min during the runs")
    else:
        said = (f"Measured {meta['date']} on {meta['cpus']} CPUs ({meta['mode']}, "
                f"{meta['rounds']} round(s) per figure{_scale_seeds(meta)}; load average "
                "1-min during the run")
    lines = [f"{said} {meta['load_min']}-{meta['load_max']}).", "",
             "| benchmark | figure | value (median) | spread | target | met? | load |",
             "|---|---|---|---|---|---|---|"]
    for f in figures:
        lines.append(f"| {f.benchmark} | {f.name} | {f.shown()} | {f.spread()} | "
                     f"{f.target or '—'} | {f.met_text()} | {f.load_text()} |")
    notes = [f"- {f.benchmark}, {f.name}: {f.note}" for f in figures if f.note]
    return "\n".join(lines + (["", *notes] if notes else []))


def _scale_seeds(meta: dict[str, Any]) -> str:
    seeds = meta.get("scale_seeds")
    return f", the scale table {seeds} seeds" if seeds and seeds != meta["rounds"] else ""


def _at_least_one(text: str) -> int:
    """An argparse type: a whole number of at least 1 (argparse names the option if not)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def replace_section(path: Path, body: str) -> bool:
    """Put ``body`` between the markers of ``path``; False if the file has no markers."""
    if not path.exists():
        return False
    text = path.read_text()
    if BEGIN not in text or END not in text:
        return False
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    path.write_text(f"{head}{BEGIN}\n{body}\n{END}{tail}")
    return True


def main(argv: list[str] | None = None) -> int:
    """Run, write the JSON and the markdown, update the docs' generated sections."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="small sizes: a fast sanity pass")
    p.add_argument("--rounds", type=int, help="rounds per benchmark (default 3; quick 2)")
    p.add_argument("--scale-seeds", type=_at_least_one,
                   help="seeds of the scale table, one episode per N and placement each "
                        "(default: --rounds)")
    p.add_argument("--only", nargs="+", choices=sorted(BENCHMARKS), help="these benchmarks")
    p.add_argument("--out", type=Path, default=HERE, help="folder for results.json, RESULTS.md")
    p.add_argument("--no-docs", action="store_true", help="leave the READMEs alone")
    p.add_argument("--from", dest="sources", type=Path, nargs="+", metavar="RESULTS_JSON",
                   help="run nothing: rebuild RESULTS.md and the docs from results.json files "
                        "(of runs of some benchmarks each, merged in order)")
    args = p.parse_args(argv)
    if args.sources:
        figures, extras, meta = merged([json.loads(f.read_text()) for f in args.sources])
    else:
        figures, extras, meta = measure(args)
    return write(figures, extras, meta, args)


def measure(args: argparse.Namespace) -> tuple[list[Figure], dict[str, str], dict[str, Any]]:
    """Run the benchmarks ``args`` ask for; figures, extra markdown, and what the run was."""
    rounds = args.rounds or (2 if args.quick else 3)
    began = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    figures, extras = run(args.only or list(BENCHMARKS), rounds, args.quick, args.scale_seeds)
    ended = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    loads = [x for f in figures for x in f.loads]
    # The span, not only its end: a full run takes 20 minutes to hours, and the load moves.
    meta = {"date": began if began == ended else f"{began} to {ended}", "cpus": os.cpu_count(),
            "python": platform.python_version(), "mode": "quick" if args.quick else "full",
            "rounds": rounds, "scale_seeds": args.scale_seeds or rounds,
            "load_min": round(min(loads, default=0.0), 1),
            "load_max": round(max(loads, default=0.0), 1)}
    return figures, extras, meta


def merged(parts: list[dict[str, Any]]) -> tuple[list[Figure], dict[str, str], dict[str, Any]]:
    """Several results.json (of some benchmarks each) as one: a benchmark measured again in a
    later part replaces its figures of the earlier ones (in its old place in the table). The
    record's date and load are those of the runs whose figures it still shows, and when those
    are several (a part that was itself merged counts as its runs), it names each."""
    by_benchmark: dict[str, list[Figure]] = {}
    source: dict[str, dict[str, Any]] = {}  # benchmark → the run its figures now come from
    for part in parts:
        got: dict[str, list[Figure]] = {}
        for raw in part["figures"]:
            figure = Figure.from_dict(raw)
            got.setdefault(figure.benchmark, []).append(figure)
        by_benchmark.update(got)
        runs = runs_of(part["meta"])
        for name in got:
            source[name] = next((run for run in runs if name in run.get("benchmarks", [name])),
                                runs[-1])
    figures = [f for group in by_benchmark.values() for f in group]
    extras = {k: v for part in parts for k, v in part["extras"].items()}
    # The runs still shown (each once: several benchmarks may come from one), in time order.
    shown = sorted({id(run): run for run in source.values()}.values(),
                   key=lambda run: str(run["date"]))
    spans = [str(run["date"]).split(" to ") for run in shown] or [["?"]]
    first, last = min(s[0] for s in spans), max(s[-1] for s in spans)
    latest = shown[-1] if shown else parts[-1]["meta"]
    meta = {k: v for k, v in latest.items() if k not in ("parts", "benchmarks")} | {
        "load_min": min((run["load_min"] for run in shown), default=0.0),
        "load_max": max((run["load_max"] for run in shown), default=0.0),
        "date": first if first == last else f"{first} to {last}"}
    if len(shown) > 1:
        meta["parts"] = [{"date": run["date"], "rounds": run.get("rounds"),
                          "load_min": run["load_min"], "load_max": run["load_max"],
                          "benchmarks": [b for b in by_benchmark if source[b] is run],
                          **({"scale_seeds": run["scale_seeds"]} if "scale_seeds" in run else {})}
                         for run in shown]
    return figures, extras, meta


def runs_of(meta: dict[str, Any]) -> list[dict[str, Any]]:
    """The runs a record's ``meta`` stands for: itself, or (a merged record) each of its parts,
    with what a part does not say (the machine, the mode) taken from the record."""
    whole = {k: v for k, v in meta.items() if k != "parts"}
    return [whole | run for run in meta.get("parts", [])] or [whole]


def write(figures: list[Figure], extras: dict[str, str], meta: dict[str, Any],
          args: argparse.Namespace) -> int:
    """results.json, RESULTS.md, the docs' sections; 0 when every target is met."""
    summary = markdown(figures, meta)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(
        {"meta": meta, "figures": [f.to_dict() for f in figures], "extras": extras}, indent=1)
        + "\n")
    record = ["# Benchmark results", "", "Written by `python -m benchmarks.run_all` "
              "(do not edit by hand; see benchmarks/README.md for what the figures mean).", "",
              summary]
    record += [f"\n## {name}\n\n{text}" for name, text in extras.items()]
    (args.out / "RESULTS.md").write_text("\n".join(record) + "\n")
    if not args.no_docs and meta["mode"] == "full":
        for doc in (HERE / "README.md", ROOT / "README.md"):
            body = summary + "\n\nThe full record: [benchmarks/RESULTS.md](" + _link(doc) + ")."
            if doc.parent == HERE and "scale" in extras:  # the scale table is shown here too
                body += "\n\n### The scale table\n\n" + extras["scale"]
            if not replace_section(doc, body):
                print(f"{doc.name}: no generated section to update", file=sys.stderr)
    print(summary)
    return 0 if all(f.met is not False for f in figures) else 1


def _link(doc: Path) -> str:
    return "RESULTS.md" if doc.parent == HERE else "benchmarks/RESULTS.md"


if __name__ == "__main__":
    sys.exit(main())
