# An example lab model (docs/lab.md): the LEGO bike with a motor dead zone of 0.08 duty.
# `ev3bike lab add` writes files like this one; `python3 -m ev3bike --once --model FILE` rides it.
format: ev3bike-model/1
name: lego+deadzone
params: lego
effects:
- {name: deadzone, width: 0.08}
