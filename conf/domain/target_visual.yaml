# The held-out test conditions (night rain, thunderstorm, snow) on the source's roads and
# traffic: the visual shift alone (the target domain before it also changed the traffic).
defaults:
  - /schema/domain@_here_
  - _self_

name: target_visual
roads: [highway, rural]
conditions: [rain_night, thunderstorm_night, snow_day]
