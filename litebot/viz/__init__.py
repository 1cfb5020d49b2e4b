"""matplotlib figures for the notebooks, one submodule per topic (e.g. ``litebot.viz.rotations``)."""
