"""Running the ``formation`` command in-process, as the CLI tests do."""

from __future__ import annotations

from click.testing import CliRunner

from formation.cli.main import main


def run(*args: str) -> tuple[int, str, str]:
    """Run ``formation ARGS`` through :func:`main`; return (code, stdout, stderr), never a traceback."""
    with CliRunner().isolation() as (stdout, stderr, _):
        code = main(list(args))
    out, err = stdout.getvalue().decode(), stderr.getvalue().decode()
    assert "Traceback" not in err
    return code, out, err
