"""Adds `$GFPAS_ROOT/conf` to Hydra's config search path, so that configs a run writes under
its project root (a searched architecture exported as `conf/model/<name>.yaml`) can be used
by name (`model=<name>`) when that root is not the source checkout.

It goes first: a project root's export is the one its runs load, even where the checkout holds
an export of the same name from a study run there (`make reproduce-tables`). A shipped
config cannot be shadowed so: a search refuses an export name that git tracks
(`gfpas.schema.validate`)."""

from __future__ import annotations

import os
from pathlib import Path

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin

_CHECKOUT_CONF = Path(__file__).resolve().parents[3] / "conf"


class GfpasRootSearchPath(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        root = os.environ.get("GFPAS_ROOT")
        if not root:
            return
        conf = Path(root).resolve() / "conf"
        if conf != _CHECKOUT_CONF:
            search_path.prepend(provider="gfpas-root", path=f"file://{conf}")
