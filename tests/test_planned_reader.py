"""The lean reader of a run's rows (fm2plan/io/planned.py): its CSV kernel gives numpy.loadtxt's
values bit for bit, and hands the text back to loadtxt when it is not plain decimals."""

from __future__ import annotations

import numpy as np
import pytest

from fm2plan.core.model import PHASES
from fm2plan.io.planned import planned_track


def _write(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    return path


def test_plain_decimals_parse_as_loadtxt_does(tmp_path):
    rng = np.random.default_rng(4)
    n = 3000
    cols = {
        "t_s": ["%.3f" % v for v in np.cumsum(rng.random(n) * 3)],
        "x_m": ["%.3f" % v for v in rng.normal(3e5, 4e5, n)],
        "y_m": ["%.3f" % v for v in rng.normal(-4e6, 1e6, n)],
        "lon": ["%.7f" % v for v in rng.uniform(-180, 180, n)],
        "lat": ["%.7f" % v for v in rng.uniform(-90, 90, n)],
        "alt_m": [("%.3f" % v).rstrip("0") for v in rng.normal(500, 700, n)],  # '12.' and '-0.5' too
        "sortie": [str(k) for k in rng.integers(1, 4, n)],
        "phase": list(rng.choice(PHASES, n)),
    }
    cols["alt_m"][0] = "+12"
    p = _write(tmp_path / "leader.csv", list(cols), list(zip(*cols.values())))
    tr = planned_track(p, "leader")
    want = np.loadtxt(p, delimiter=",", skiprows=1, usecols=[0, 1, 2, 5])
    assert np.array_equal(np.column_stack([tr.t, tr.xyz]), want)
    assert np.array_equal(tr.sortie, np.array(cols["sortie"], int))
    assert [PHASES[k] for k in tr.phase] == cols["phase"]


@pytest.mark.parametrize("odd", ["1e3", "nan", "12.5.1", "", '"7"', "0x10", "1234567890123456.5"])
def test_anything_else_is_read_by_loadtxt_or_refused(tmp_path, odd):
    rows = [["0.0", "1.5", "2.5", "3.5"], ["1.0", odd, "2.0", "3.0"], ["2.0", "1.0", "2.0", "3.0"]]
    p = _write(tmp_path / "u.csv", ["t_s", "x_m", "y_m", "alt_m"], rows)
    try:
        want = np.loadtxt(p, delimiter=",", skiprows=1)
    except ValueError:
        with pytest.raises(Exception, match="cannot read u.csv"):
            planned_track(p, "u")
        return
    tr = planned_track(p, "u")
    np.testing.assert_array_equal(np.column_stack([tr.t, tr.xyz]), want)
