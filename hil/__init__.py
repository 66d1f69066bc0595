"""Hardware in the loop over CAN (python-can + cantools).

- :mod:`~rssbench.hil.dbc` -- the DBC (``models/can/rss_tool.dbc``), the name mapping, the codec
- :mod:`~rssbench.hil.assembler` -- sensor frames -> samples: pairing, counters, staleness
- :mod:`~rssbench.hil.runner` -- the live runner (``rssbench hil run``), observers
- :mod:`~rssbench.hil.emulator` -- the MuJoCo simulator as the tool (``rssbench hil emulate``)
- :mod:`~rssbench.hil.replay` -- a log through the filter offline (``rssbench hil replay``)
- :mod:`~rssbench.hil.logs`, :mod:`~rssbench.hil.status`, :mod:`~rssbench.hil.setup`

Imports go one way: hil uses sim and filter; nothing there imports hil; hil never imports rerun.
"""
