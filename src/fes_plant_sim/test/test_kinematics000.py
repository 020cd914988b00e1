"""Paper 000 kinematics: the closed form against the DH product, the standing head height."""

import csv
import io
import json
import math

from fes_plant_sim import kinematics000 as k
from fes_plant_sim import kinematics000_report as report
import pytest


@pytest.mark.parametrize('theta', k.configurations())
def test_closed_form_equals_the_dh_product(theta: tuple) -> None:
    closed = k.joint_positions(k.P3_CHAIN, theta)
    product = k.joint_positions_dh(k.P3_CHAIN, theta)
    for name in k.POINTS:
        assert closed[name] == pytest.approx(product[name], abs=1e-9)


def test_p3_stands_at_178_cm_with_every_joint_above_the_origin() -> None:
    standing = k.table()[-1]
    assert standing['head_y_cm'] == pytest.approx(178.0, abs=1e-9)
    assert standing['knee_y_cm'] == pytest.approx(50.7)
    assert standing['hip_y_cm'] == pytest.approx(50.7 + 43.6)
    assert standing['neck_y_cm'] == pytest.approx(50.7 + 43.6 + 51.3)
    for name in k.POINTS:
        assert standing[f'{name}_x_cm'] == pytest.approx(0.0, abs=1e-9)


def test_seated_configuration_by_hand() -> None:
    # Configuration 1: shank at 105 deg, thigh at 105 + 278 = 23 deg, trunk at 98 deg (cumulative).
    first = k.table()[0]
    knee = (50.7 * math.cos(math.radians(105)), 50.7 * math.sin(math.radians(105)))
    thigh = math.radians(23)
    hip = (knee[0] + 43.6 * math.cos(thigh), knee[1] + 43.6 * math.sin(thigh))
    assert (first['knee_x_cm'], first['knee_y_cm']) == pytest.approx(knee, abs=1e-3)
    assert (first['hip_x_cm'], first['hip_y_cm']) == pytest.approx(hip, abs=1e-3)


def test_head_rises_monotonically_from_sitting_to_standing() -> None:
    heights = [row['head_y_cm'] for row in k.table()]
    assert heights == sorted(heights) and heights[0] < 150.0


def test_command_prints_json_and_csv(capsys: pytest.CaptureFixture) -> None:
    assert report.main(['--format', 'json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data['rows']) == 5 and data['rows'][-1]['head_y_cm'] == pytest.approx(178.0)
    assert report.main(['--format', 'csv']) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert [float(r['theta11_deg']) for r in rows] == list(k.THETA_11_DEG)


def test_command_draws_four_png_figures(tmp_path, capsys: pytest.CaptureFixture) -> None:
    assert report.main(['--format', 'csv', '--figures', str(tmp_path)]) == 0
    pngs = sorted(tmp_path.glob('*.png'))
    assert len(pngs) == 4
    for path in pngs:
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
