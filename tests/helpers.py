"""Checks shared by the command-line tests."""


def one_error_line(capsys, *words) -> str:
    """The one line a refused command wrote to stderr, checked to hold every word."""
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    for w in words:
        assert w in err[0], err[0]
    return err[0]
