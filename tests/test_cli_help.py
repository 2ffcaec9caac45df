"""A command line that explains itself: defaults in every help, the 19 names listed, --version, a clean stdout."""

import subprocess
import sys
from importlib.metadata import version

import pytest

from jaxbody.cli import build_parser, main
from jaxbody.measurements import MEASUREMENT_NAMES


def _help(command):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([command, "--help"])
    assert e.value.code == 0


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"jaxbody {version('jaxbody')}"


@pytest.mark.parametrize("command", ["synth", "measure", "train", "impute", "reshape", "demo", "fit-scan", "app"])
def test_every_option_of_every_command_has_help_and_its_default(command):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    for action in sub._actions:
        if action.dest == "help":
            continue
        assert action.help, f"{command} {action.option_strings or action.dest} has no help"
        text = sub._get_formatter()._get_help_string(action)
        if action.option_strings and action.default not in (None, False):
            assert "default" in text, f"{command} {action.option_strings}: its default is not shown"


@pytest.mark.parametrize("command", ["reshape", "impute"])
def test_reshape_and_impute_list_the_19_names_with_units(command, capsys):
    _help(command)
    out = capsys.readouterr().out
    for name in MEASUREMENT_NAMES:
        assert f"  {name} " in out
    assert "(default: female)" in out and "--units" in out


def test_a_reader_that_goes_away_ends_quietly():
    """``jaxbody ... --json | head -c 10``: no 'Broken pipe' error, no traceback (the pipe closed before it writes)."""
    proc = subprocess.Popen([sys.executable, "-m", "jaxbody.cli", "reshape", "height=170cm", "weight=65kg",
                             "--no-exact", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # the reader is gone before the body is made
    err = proc.stderr.read()
    assert proc.wait() == 1 and err == "", err


@pytest.mark.slow
def test_warp_says_nothing_on_stdout_when_anny_is_built(tmp_path):
    """Anny's skinning (Warp) prints its start-up banner on stdout unless told not to: --json output stays JSON."""
    code = ("from jaxbody.data.synth import mean_body; v = mean_body('female'); print('only this')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0 and done.stdout == "only this\n", done.stdout
