"""Commands on results and parameters: report and params."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ..errors import FuzzysegError
from ..io.configfile import load_config
from .app import cli
from .options import LOGS, _say
from .progress import progress_for


@cli.command()
@click.argument("results", nargs=-1, metavar="[RES.mcap ...]")
@click.option("--out", "-o", type=str, default=None, help="Output folder [logs/report].")
@click.option("--compare", multiple=True, metavar="NAME=FILE.tum",
              help="An external trajectory (TUM format) to put beside ours, e.g. amcl=amcl.tum.")
@click.option("--json", "as_json", is_flag=True, help="Print metrics.json to stdout.")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing but errors.")
def report(results: tuple[str, ...], out: str | None, compare: tuple[str, ...], as_json: bool,
           quiet: bool) -> None:
    """Trajectory and error figures, metrics.json and report.md from localization results.

    Without arguments, reports on every logs/**/*.localized.mcap (sub-folders too).

    \b
    Examples:
      fuzzyseg report
      fuzzyseg report logs/a.localized.mcap logs/b.localized.mcap --out logs/ab
      fuzzyseg report logs/run.localized.mcap --compare amcl=amcl.tum --json
    """
    from ..io.results import read_results
    from ..report.many import MAX_PANELS
    from ..report.metrics import read_tum
    from ..report.report import make_many_report, make_report, report_files

    paths = [Path(p) for p in results] or sorted(LOGS.glob("**/*.localized.mcap"))
    if not paths:
        raise FuzzysegError("no results given and no logs/**/*.localized.mcap found; "
                            "run fuzzyseg localize first")
    external = {}
    for item in compare:
        name, sep, file = item.partition("=")
        if not sep or not name or not file:
            raise FuzzysegError(f"--compare {item!r}: expected NAME=FILE.tum")
        external[name] = read_tum(file)
    target = Path(out) if out else LOGS / "report"
    progress = progress_for("report", quiet or as_json, counting="reading results",
                            phase="reading results")

    def each(**kwargs: bool):  # noqa: ANN202 - the runs, read one by one as counted
        for i, p in enumerate(paths):
            yield read_results(p, **kwargs)
            progress(i + 1, len(paths))
            if i + 1 == len(paths):
                progress.phase("drawing the figures and writing the report")

    if len(paths) > MAX_PANELS:  # one run in memory at a time
        metrics = make_many_report(each(with_beliefs=False), target, compare=external)
    else:
        metrics = make_report(list(each()), target, compare=external)
    progress.close()
    if as_json:
        click.echo(json.dumps(metrics, indent=1))
        return
    fit = ", scan_fit.png" if len(paths) <= MAX_PANELS and any(
        r["scan_fit"] for r in metrics["runs"]) else ""
    _say(quiet, f"wrote {target}/" + ", ".join(report_files(len(paths))) + fit)
    for r in metrics["runs"]:
        if r["converged"] and r["position_error_m"]["mean"] is not None:
            pe, he = r["position_error_m"], r["heading_error_deg"]
            _say(quiet, f"  {r['name']}: converged at {r['convergence_time_s']:.1f} s, position "
                        f"mean {pe['mean']:.3f} max {pe['max']:.3f} m, heading mean "
                        f"{he['mean']:.1f} max {he['max']:.1f}°, box {r['box_containment']:.0%}")
        elif r["converged"]:
            _say(quiet, f"  {r['name']}: converged at {r['convergence_time_s']:.1f} s "
                        "(no ground truth to score against)")
        else:
            _say(quiet, f"  {r['name']}: never converged")
        if r["scan_fit"] is not None:
            f = r["scan_fit"]
            _say(quiet, f"    scan fit: median {f['median_m']:.3f} m, "
                        f"{100 * f['within_10cm']:.1f} % within 10 cm ({f['scans']} scans)")
    for r in metrics["compare"]:
        pe = r["position_error_m"]
        if pe["mean"] is None:
            _say(quiet, f"  {r['name']} (compared): no pose inside the first run's window")
            continue
        _say(quiet, f"  {r['name']} (compared, same window): position mean {pe['mean']:.3f} "
                    f"max {pe['max']:.3f} m, heading mean {r['heading_error_deg']['mean']:.1f}°")


@cli.command()
@click.option("--config", "config_path", type=str, default=None, metavar="FILE.toml")
@click.option("--set", "sets", multiple=True, metavar="SECTION.NAME=VALUE")
def params(config_path: str | None, sets: tuple[str, ...]) -> None:
    """Print every parameter in force, as TOML (a starting point for --config).

    \b
    Examples:
      fuzzyseg params > my.toml
      fuzzyseg params --set grid.cell_size=0.05 --config my.toml
    """
    cfg = load_config(config_path, sets)
    for section, values in cfg.to_dict().items():
        click.echo(f"[{section}]")
        for k, v in values.items():
            if isinstance(v, str):
                v = json.dumps(v)
            elif isinstance(v, bool):
                v = str(v).lower()
            elif isinstance(v, tuple | list):
                v = json.dumps(list(v))
            click.echo(f"{k} = {v}")
        click.echo("")
