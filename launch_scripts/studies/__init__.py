"""The studies behind docs/results: ``studies`` (intercept and dropout studies with the in-process
engine), ``nav_tables`` (the thesis's Tables 8.1, 9.1, 10.1), ``radio_study`` with ``radio_report``
(injected against real radio loss) and ``radiolab`` (the radio lab it runs in)."""
