"""Stopping a motor says how (coast, brake, hold); duty 0 is not coast; the program leaves no motor holding.

The fake kernel keeps the H-bridge as lego-linux-drivers does: ``ev3/legoev3_motor.c``
``set_duty_cycle`` selects RUN_REVERSE for duty 0 (``ev3/ev3_ports_out.c``: pin1
input, pin2 high), ``__legoev3_motor_stop`` sets COAST (both pins low), BRAKE
(both high) or turns the hold loop on.
"""
from hal_rig import hardware


def _open(make_rig):
    rig = make_rig(hardware())
    rig.hw.open(rig.hardware_config)
    rig.world.sleep_until(0.01)
    return rig


def test_duty_zero_in_run_direct_is_not_coast(make_rig):
    rig = _open(make_rig)
    rig.hw.set_steer_pct(30)
    assert rig.world.bridge("steer") == "forward"
    rig.hw.set_steer_pct(0)
    assert rig.world.bridge("steer") == "reverse"           # driven at PWM 0, not free
    rig.world.sleep_until(0.02)
    assert rig.tree["steer"].read("state") == "running" and rig.tree["steer"].read("duty_cycle") == "0"


def test_each_stop_action_is_what_the_kernel_does(make_rig):
    rig = _open(make_rig)
    hw, world = rig.hw, rig.world
    hw.set_steer_pct(20)
    hw.stop_motor("steer", "coast")
    assert world.bridge("steer") == "coast"
    hw.set_kick_pct(20)
    hw.stop_motor("kickstand", "hold")
    world.sleep_until(0.02)
    assert world.bridge("kickstand") == "hold" and rig.tree["kickstand"].read("state") == "holding"
    hw.stop_motor("drive", "brake")
    assert world.bridge("drive") == "brake"
    # the next duty runs the motor again (run-direct), once
    seen = len(world._motors["kickstand"].commands_seen)
    hw.set_kick_pct(-20)
    world.sleep_until(0.03)
    assert world.bridge("kickstand") == "reverse"
    hw.set_kick_pct(-20)
    hw.set_kick_pct(-20)
    world.sleep_until(0.04)
    assert world._motors["kickstand"].commands_seen[seen:] == ["run-direct"]
    assert rig.bike.kick_pct == -20


def test_a_stopped_steer_stays_stopped_and_costs_no_write_per_tick(make_rig):
    rig = _open(make_rig)
    hw, world = rig.hw, rig.world
    hw.set_steer_pct(10)
    hw.stop_motor("steer", "coast")
    before = list(world._motors["steer"].commands_seen)
    for k in range(5):
        world.sleep_until(0.02 + 0.01 * k)       # ticks in which the runtime writes nothing
    assert world._motors["steer"].commands_seen == before + ["stop"] and world.bridge("steer") == "coast"
    hw.set_steer_pct(15)
    assert world.bridge("steer") == "forward" and world.motor_files()["steer"] == (15, "run-direct")


def test_close_leaves_every_motor_coasting(make_rig):
    rig = _open(make_rig)
    rig.hw.set_kick_pct(-20)
    rig.hw.stop_all()
    assert rig.world.bridge("kickstand") == "hold"      # between rides the stand stays pressed
    rig.hw.close()
    for role in ("steer", "drive", "kickstand"):
        assert rig.world.bridge(role) == "coast", role       # no position loop after the program
        assert rig.tree[role].read("stop_action") == "coast"
