"""Subcommands of the ``fiberbond`` CLI, one module each (see ``workbench.cli``)."""

import argparse


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show each flag's default, unless the help already names it or there is none."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default is None or action.default is argparse.SUPPRESS or "(default" in text:
            return text
        return super()._get_help_string(action)
