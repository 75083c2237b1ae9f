"""The simulation plant against the exact zero-order-hold discretisation of thesis eq. 2.5."""
import numpy as np
import pytest
from scipy.linalg import expm

from ev3bike.physics import Plant, load_params, state_space
from ev3bike.physics.effectbase import Effect, ParamSpec


@pytest.fixture(scope="module")
def lego():
    return load_params("lego")


def zoh(ss, ts):
    n = ss.A.shape[0]
    big = expm(np.block([[ss.A, ss.B], [np.zeros((1, n + 1))]]) * ts)
    return big[:n, :n], big[:n, n]


def test_steps_like_the_exact_discretisation(lego):
    plant, ss = Plant(lego), state_space(lego, 0.531)
    Ad, Bd = zoh(ss, 0.01)
    s, x = plant.initial_state([0.01, 0.0, 0.0, 0.0]), np.array([0.01, 0.0, 0.0, 0.0])
    rng = np.random.default_rng(1)
    for u in rng.uniform(-0.3, 0.3, 40):
        s, x = plant.step(s, u, 0.531, 0.01), Ad @ x + Bd * u
    assert np.max(np.abs(s[:4] - x)) <= 1e-7 * np.max(np.abs(x))


def test_batch_rows_are_independent_bikes(lego):
    plant = Plant(lego)
    batch = plant.initial_state([0.01, 0.0, 0.0, 0.0], batch=3)
    u, v = np.array([0.2, -0.1, 0.0]), np.array([0.531, 0.3, 0.45])
    batch = plant.step(batch, u, v, 0.01)
    for i in range(3):
        single = plant.step(plant.initial_state([0.01, 0.0, 0.0, 0.0]), u[i], v[i], 0.01)
        np.testing.assert_allclose(batch[i], single, rtol=1e-14, atol=1e-16)


def test_duty_saturates_at_full_scale(lego):
    plant = Plant(lego)
    s0 = plant.initial_state()
    np.testing.assert_allclose(plant.step(s0, 3.0, 0.5, 0.01), plant.step(s0, 1.0, 0.5, 0.01))


def test_gyro_reads_with_its_gain(lego):
    plant = Plant(lego)
    angle, rate = plant.measure(plant.initial_state([0.0, 0.02, 0.5, 0.0]))
    assert angle == 0.02 and rate == pytest.approx(0.985 * 0.5)


class _Play(Effect):
    name = "test_play"
    parameters = (ParamSpec("half_width", 0.0, 0.0, 0.2, "rad", "play"),
                  ParamSpec("stiffness", 200.0, 1.0, 1e5, "N m/rad", "contact stiffness"))
    max_substep_s = 2e-4

    def steer_play(self):
        return self.half_width, self.stiffness, 0.05


def test_a_stiff_joint_without_play_behaves_as_the_rigid_steer(lego):
    rigid, split = Plant(lego), Plant(lego, [_Play(half_width=0.0, stiffness=2000.0)])
    s, t = rigid.initial_state([0.01, 0, 0, 0]), split.initial_state([0.01, 0, 0, 0])
    for _ in range(20):
        s, t = rigid.step(s, 0.2, 0.531, 0.01), split.step(t, 0.2, 0.531, 0.01)
    np.testing.assert_allclose(t[:4], s[:4], rtol=2e-2, atol=1e-4)


def test_play_lets_the_motor_move_before_the_fork(lego):
    plant = Plant(lego, [_Play(half_width=np.radians(5), stiffness=200.0)])
    s = plant.step(plant.initial_state(), 0.3, 0.531, 0.005)
    motor_angle, _ = plant.steer_motor(s)
    assert motor_angle > 5e-4 and abs(s[1]) < 1e-9    # the fork has not been touched yet
