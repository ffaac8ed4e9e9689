# The target domain: the paper's held-out test conditions (night rain, thunderstorm, snow).
defaults:
  - /schema/domain@_here_
  - _self_

name: target
roads: [highway, rural]
conditions: [rain_night, thunderstorm_night, snow_day]
