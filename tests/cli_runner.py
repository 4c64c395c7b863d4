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


def assert_refused(args: tuple[str, ...], message: str) -> None:
    """``formation ARGS`` exits 2 with one line of stderr that contains ``message``."""
    code, _, err = run(*args)
    assert code == 2, args
    assert message in err and err.count("\n") == 1, (args, err)
