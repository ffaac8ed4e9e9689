# The target domain: the paper's held-out test conditions (night rain, thunderstorm, snow), and
# traffic the demonstrations never showed, as the paper's target changed where and how the car
# drove: a 3-lane highway (the source has 4) with denser, faster traffic (24 cars at 16 m gaps,
# 30 m/s against 20 at 30 m and 25 m/s), and twice the cars on a faster rural loop.
# `domain=target_visual` is the visual shift alone, for comparison.
defaults:
  - /schema/domain@_here_
  - _self_

name: target
roads: [highway, rural]
conditions: [rain_night, thunderstorm_night, snow_day]
road_settings:
  highway: {vehicles: 24, spacing_m: 16.0, target_speed: 30.0, lanes: 3}
  rural: {vehicles: 12, spacing_m: 40.0, target_speed: 12.0, lanes: 2}
