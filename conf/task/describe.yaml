# The layer table of `model`: python -m gfpas task=describe model=large
defaults:
  - /schema/describe@_here_
  - _self_
