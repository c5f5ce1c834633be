"""Run the command line in-process, as the CLI tests do."""

from __future__ import annotations

import contextlib
import io

import torch

from dacairl.ui.cli import main


def cli(argv) -> tuple[int, str, str]:
    """``main(argv)`` in-process: (exit code, stdout, stderr), also for argparse's SystemExit."""
    torch.set_num_threads(1)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()
