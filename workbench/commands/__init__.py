"""Subcommands of the ``fiberbond`` CLI, one module each (see ``workbench.cli``)."""

import argparse

HelpFormatter = argparse.ArgumentDefaultsHelpFormatter
