"""Encoder-decoder of section 3.2.3 (eqs. 3.29-3.34), Table 3.2 robot on gait A's template."""

from __future__ import annotations

import numpy as np
import pytest

from bipedcli.control.encdec import EncoderDecoder, levenberg_marquardt
from bipedcli.control.vslipsl import NaturalReference
from bipedcli.errors import JobFailedError
from bipedcli.store import open_library


@pytest.fixture(scope="module")
def ref_a():
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.store.paths import shipped_library_path

    mp = pytest.MonkeyPatch()
    mp.delenv("BIPEDCLI_SHIPPED_LIBRARY", raising=False)
    try:
        lib = open_library(shipped_library_path())
        return NaturalReference(result_from_entry(lib.get("slipsl-A")))
    finally:
        mp.undo()


def _states(ref, n):
    ss = ref.ss_path
    for x in np.linspace(ss.lo, ss.hi, n):
        k, s = ss.locate(x)
        st = ss.state(k, s)[0]
        yield st[:4], st[4:]


def test_levenberg_marquardt_solves_a_nonlinear_system():
    def fun(x):
        F = np.array([x[0] ** 2 + x[1] ** 2 - 4.0, np.exp(x[0]) - x[1]])
        J = np.array([[2 * x[0], 2 * x[1]], [np.exp(x[0]), -1.0]])
        return F, J

    x, it, r = levenberg_marquardt(fun, np.array([1.0, 1.0]))
    assert r < 1e-12 and it < 50
    np.testing.assert_allclose(fun(x)[0], 0.0, atol=1e-12)


def test_decode_then_encode_returns_the_template_state(ref_a):
    ed = EncoderDecoder(p_template=ref_a.p)
    for qb, qbd in _states(ref_a, 40):
        q, qd, _ = ed.decode(qb, qbd)
        qb2, qbd2 = ed.encode(q, qd)
        np.testing.assert_allclose(qb2, qb, atol=1e-9)
        np.testing.assert_allclose(qbd2, qbd, atol=1e-8)
    t = ed.timing()
    assert t["encode"]["calls"] == 40 and t["decode"]["calls"] == 40


def test_encoder_matches_the_closed_form_and_decoder_matches_the_template(ref_a):
    ed = EncoderDecoder(p_template=ref_a.p)
    robot = ed.robot
    u = np.array([300.0, -20.0, 150.0])  # a stiffness response
    for qb, qbd in _states(ref_a, 12):
        q, qd, qdd = ed.decode(qb, qbd, u)
        pos_t, vel_t, _, acc_t = ed._tmpl(qb, qbd, u)
        np.testing.assert_allclose(robot.com(q, p=ed.p_r), pos_t[:2], atol=1e-10)
        np.testing.assert_allclose(robot.swing_foot(q, p=ed.p_r), pos_t[2:], atol=1e-10)
        assert abs(q[4]) < 1e-10 and abs(qd[4]) < 1e-10  # torso upright (eq. 3.31-3.32)
        np.testing.assert_allclose(robot.com_velocity(q, qd, p=ed.p_r), vel_t[:2], atol=1e-10)
        _, _, J, jdqd = ed._robot(q, qd)
        np.testing.assert_allclose(J @ qdd + jdqd, acc_t, atol=1e-8)  # eq. 3.33 rows
        null = np.linalg.svd(J)[2][-1]  # the free direction: qddot* has none of it
        assert abs(null @ qdd) < 1e-8 * max(1.0, np.linalg.norm(qdd))
        assert q[0] - q[1] > 0 and q[3] - q[2] > 0  # both knees flexed forward
        qb_lm, _ = ed.encode(q, qd)
        np.testing.assert_allclose(qb_lm, ed.template_from_points(pos_t[:2], pos_t[2:]),
                                   atol=1e-10)


def test_decode_double_stance_keeps_the_foot(ref_a):
    ed = EncoderDecoder(p_template=ref_a.p)
    qb, qbd = next(_states(ref_a, 2))
    q0, _, _ = ed.decode(qb, qbd)
    foot = ed.robot.swing_foot(q0, p=ed.p_r)
    com = ed.robot.com(q0, p=ed.p_r)
    q, qd, qdd = ed.decode_ds(com + np.array([0.001, 0.0]), [0.7, 0.0], [0.0, float(foot[0])], foot,
                              u=[100.0, -50.0])
    np.testing.assert_allclose(ed.robot.swing_foot(q, p=ed.p_r), foot, atol=1e-10)
    np.testing.assert_allclose(ed.robot.swing_foot_velocity(q, qd, p=ed.p_r), 0.0, atol=1e-10)
    assert np.all(np.isfinite(qdd))


def test_unreachable_template_state_is_refused(ref_a):
    ed = EncoderDecoder(p_template=ref_a.p)
    qb, qbd = next(_states(ref_a, 2))
    qb = qb.copy()
    qb[1] += 1.0  # main mass 1 m higher: beyond the robot's legs
    with pytest.raises(JobFailedError, match="decoder did not converge"):
        ed.decode(qb, qbd)
