"""
The ``fes`` script answers a wrong name with what exists, and its shell puts the venv first.

Runs the script itself, as a user would (its set-up step finds everything up to date).
"""

import os
import pathlib
import subprocess

FES = pathlib.Path(__file__).resolve().parents[3] / 'fes'


def fes(*args: str, env: dict = None, stdin: str = '') -> subprocess.CompletedProcess:
    return subprocess.run([str(FES), *args], input=stdin, capture_output=True, text=True,
                          env=env or dict(os.environ), timeout=120)


def test_run_with_a_wrong_executable_lists_the_package_s() -> None:
    result = fes('run', 'fes_control', 'nonexistent')
    assert result.returncode == 2
    assert "package 'fes_control' has no executable 'nonexistent'" in result.stderr
    assert 'controller supervisor' in result.stderr


def test_run_with_a_wrong_package_lists_every_package() -> None:
    result = fes('run', 'fes_contrl', 'controller')
    assert result.returncode == 2
    assert "no package 'fes_contrl'" in result.stderr
    for package, executable in (('fes_stimulator', 'stimulator_emulator'),
                                ('fes_bringup', 'live_view'), ('fes_plant_sim', 'plant')):
        assert any(line.split()[:1] == [package] and executable in line.split()
                   for line in result.stderr.splitlines()), result.stderr


def test_bench_with_a_wrong_name_lists_the_benchmarks() -> None:
    result = fes('bench', 'stim_latenc')
    assert result.returncode == 2
    assert "unknown benchmark 'stim_latenc' (did you mean 'stim_latency'?)" in result.stderr
    assert 'paper002_experiment' in result.stderr


def test_the_shell_s_python_is_the_venv_s_whatever_bashrc_does(tmp_path: pathlib.Path) -> None:
    # An rc file like pyenv's or conda's: another python first on PATH, and again before every
    # prompt.
    other = tmp_path / 'other'
    other.mkdir()
    (other / 'python').write_text('#!/bin/sh\necho not the venv python\n')
    (other / 'python').chmod(0o755)
    (tmp_path / '.bashrc').write_text(f'export PATH={other}:$PATH\n'
                                      f'PROMPT_COMMAND="PATH={other}:\\$PATH"\n')
    result = fes('shell', env={**os.environ, 'HOME': str(tmp_path)},
                 stdin='command -v python\npython -c "import fes_bringup, rclpy; print(42)"\n')
    assert result.returncode == 0, result.stderr
    lines = result.stdout.split()
    assert lines[0] == str(FES.parent / '.venv' / 'bin' / 'python')
    assert lines[1] == '42'
