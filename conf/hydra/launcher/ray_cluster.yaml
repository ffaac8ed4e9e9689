# @package hydra.launcher
# Jobs of a sweep as Ray tasks (hydra-ray-launcher), one CPU each: on a running cluster
# (RAY_ADDRESS=auto after `ray start --head` on this machine, or host:port / ray://host:10001),
# or, with RAY_ADDRESS unset, on a Ray instance the launcher starts here. docs/cluster.md.
# (Not named `ray`: that is the plugin's own config, which cannot join a running cluster.)
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: ${oc.env:RAY_ADDRESS,null}
    # hydra-ray-launcher 1.2.2 otherwise asks for a 75 MB object store, which a cluster being
    # joined refuses (its store is sized when it starts); null leaves it to Ray.
    object_store_memory: null
    # CPUs of a Ray instance started here (null: all); a joined cluster has its own.
    num_cpus: null
    include_dashboard: false
  remote:
    num_cpus: 1
