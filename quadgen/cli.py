"""The ``quadgen`` console script: one subcommand per module.

Each subcommand module provides ``add_arguments(parser)`` and ``run(args) -> int``; this file
only wires them up, so a new subcommand is one entry in ``SUBCOMMANDS``.
"""
import argparse
import importlib
import sys

# name -> (module, one-line help)
SUBCOMMANDS = {
    "verify": ("quadgen.verify", "check every compiled kernel against finite differences and the closed form"),
    "campaign": ("quadgen.campaign_cli", "many seeds of a scenario in parallel (local processes or Dask): results table, report, histogram"),
    "robustness": ("quadgen.robustness", "how safety degrades: a campaign per fault level (noise, latency, drops, mismatch, lag)"),
    "simulate": ("quadgen.simulate_cli", "fly the paper's static or dynamic experiment (or a scenario file): log, summary, figures, animation"),
}


def build_parser():
    parser = argparse.ArgumentParser(prog="quadgen", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(p)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    return importlib.import_module(args._module).run(args)


if __name__ == "__main__":
    sys.exit(main())
