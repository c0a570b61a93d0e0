"""Stage orchestration, point-cloud extraction, sinks and the `iw` command line."""
