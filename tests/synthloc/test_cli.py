import pytest

from synthloc import cli


def make_parser():
    parser = cli.new_parser("tool", "a tool")
    sub = parser.add_subparsers(dest="command", required=True)
    run = cli.add_command(sub, "go", "do it", "tool go --n 3")
    run.add_argument("--n", type=int, default=1)
    return parser


def test_exit_codes_and_one_line_errors(capsys):
    parser = make_parser()
    assert cli.run(parser, ["go", "--n", "2"], lambda args: 0) == 0
    assert cli.run(parser, ["go", "--n", "x"], lambda args: 0) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid int value: 'x'" in err

    def bad_input(args):
        raise ValueError("--size 'abc': expected WIDTHxHEIGHT\nsecond line")

    assert cli.run(parser, ["go"], bad_input) == 2
    err = capsys.readouterr().err
    assert err == "tool: error: --size 'abc': expected WIDTHxHEIGHT second line\n"

    def bug(args):
        raise KeyError("oops")

    assert cli.run(parser, ["go"], bug) == 1
    assert "internal error" in capsys.readouterr().err
    assert cli.run(parser, ["go", "--debug"], bug) == 1
    assert "Traceback" in capsys.readouterr().err


def test_help_has_worked_example(capsys):
    assert cli.run(make_parser(), ["go", "--help"], lambda args: 0) == 0
    assert "example:\n  tool go --n 3" in capsys.readouterr().out


def test_parse_size():
    assert cli.parse_size("640x480") == (640, 480)
    for bad in ["640", "0x3", "axb", "1x2x3"]:
        with pytest.raises(ValueError, match="--size"):
            cli.parse_size(bad)
