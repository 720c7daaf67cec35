"""The ``fuzzyseg`` command group (the commands are in this package's other modules)."""

from __future__ import annotations

import click

from .. import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="fuzzyseg")
@click.option("--no-cache", is_flag=True,
              help="Use no cache folder: rebuild precomputed arrays, and compile the kernels "
                   "that are not installed, in this run only (also FUZZYSEG_NO_CACHE=1).")
def cli(no_cache: bool) -> None:
    """Mobile robot localization with fuzzy segments (Herrero-Pérez et al., 2013).

    \b
    The first three commands a user types:
      fuzzyseg simulate                          # office world, 180 s -> logs/office-seed0.mcap
      fuzzyseg localize logs/office-seed0.mcap   # -> logs/office-seed0.localized.mcap
      fuzzyseg report                            # every logs/**/*.localized.mcap -> logs/report/

    \b
    Compiled kernels and precomputed arrays are cached in $XDG_CACHE_HOME/fuzzyseg
    (default ~/.cache/fuzzyseg; $FUZZYSEG_CACHE_DIR overrides it), at most
    $FUZZYSEG_CACHE_MAX_MB (default 512) of arrays; `make install` compiles the kernels
    once, into the package, and a run copies them from there.
    """
    from ..io.cache import configure

    configure(use_cache=not no_cache)
