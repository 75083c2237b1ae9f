"""The fake sysfs tree behaves as the ev3dev drivers do where a program could tell, read through the real
python-ev3dev2 (lego-linux-drivers sensors/lego_sensor_class.c, sensors/ev3_uart_sensor_defs.c)."""
import errno
import os

import pytest

from hal_rig import hardware


def _ev3dev2(rig):
    rig.hw.open(rig.hardware_config)      # sets FAKE_SYS and the root, imports ev3dev2
    import ev3dev2
    import ev3dev2.sensor
    ev3dev2.Device.DEVICE_ROOT_PATH = os.path.join(rig.tree.root, "class")
    return ev3dev2


def test_a_value_beyond_num_values_is_enxio_and_a_mode_change_moves_the_limit(make_rig):
    rig = make_rig()
    ev3dev2 = _ev3dev2(rig)
    gyro = ev3dev2.sensor.Sensor("in2", driver_name="lego-ev3-gyro")
    assert gyro.mode == "GYRO-RATE" and gyro.num_values == 1
    gyro.value(0)
    with pytest.raises(OSError) as caught:          # value_show: index >= num_values -> -ENXIO
        gyro.value(1)
    assert caught.value.errno == errno.ENXIO
    gyro.mode = "GYRO-G&A"
    rig.world.sleep_until(0.01)                     # the fake kernel acts on the mode write
    assert gyro.num_values == 2
    assert isinstance(gyro.value(1), int)           # the rate, now that the mode has two values
    with pytest.raises(OSError) as caught:
        gyro.value(2)
    assert caught.value.errno == errno.ENXIO
    us = ev3dev2.sensor.Sensor("in4", driver_name="lego-ev3-us")
    for n in range(1, 8):
        with pytest.raises(OSError):
            us.value(n)


def test_bin_data_format_is_the_drivers(make_rig):
    rig = make_rig()
    ev3dev2 = _ev3dev2(rig)
    us = ev3dev2.sensor.Sensor("in4", driver_name="lego-ev3-us")
    assert us.mode == "US-DIST-CM" and us.bin_data_format == "s16"     # LEGO_SENSOR_DATA_S16
    us.mode = "US-LISTEN"
    rig.world.sleep_until(0.01)
    assert us.bin_data_format == "s8"                                   # LEGO_SENSOR_DATA_S8
    gyro = ev3dev2.sensor.Sensor("in2", driver_name="lego-ev3-gyro")
    assert gyro.bin_data_format == "s16"


def test_a_ride_and_an_unplug_still_work_over_the_enxio_files(make_rig):
    rig = make_rig(hardware(gyros=[{"port": "in2", "sign": 1}, {"port": "in3", "sign": -1}]))
    rig.hw.open(rig.hardware_config)
    for k in range(1, 20):
        rig.hw.sleep_until(k * 0.01)
        rig.hw.gyro_dps()
    rig.world.unplug("in3")
    assert not os.path.exists(rig.tree["gyro1"].path)
