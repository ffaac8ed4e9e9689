# Table 2 (behavioural cloning) in markdown from the store's task=bc runs at this preset.
defaults:
  - /schema/bc_table@_here_
  - _self_

output: ${paths.root_dir}/reports/table2_${preset.name}.md
