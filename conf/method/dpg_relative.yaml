# DPG with the scale-free temperature: the gate's temperature is eta x the batch's median
# |chi| (floored at temperature_floor), so eta no longer depends on the task's reward scale.
defaults:
  - dpg
  - _self_
name: dpg_relative
temperature: relative
