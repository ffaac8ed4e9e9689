# The source domain: where demonstrations are recorded (paper Sec. 4.1's training conditions).
defaults:
  - /schema/domain@_here_
  - _self_

name: source
roads: [highway, rural]
conditions: [sunny, overcast_day, overcast_night, rain_day, fog_day, thunderstorm_day]
