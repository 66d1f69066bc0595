"""rssbench: a physics test bench for the attitude measurement of push-the-bit rotary steerable tools.

Subpackages (installed from the repository's top-level folders):

- :mod:`rssbench.sim`    -- sensor streams: the data contract, the paper's noise model, simulators
- :mod:`rssbench.filter` -- attitude and survey math, the UKF core, the paper's filter, baselines
- :mod:`rssbench.hil`    -- CAN hardware-in-the-loop
- :mod:`rssbench.viz`    -- figures and Rerun views (the only code that imports rerun)

Imports go one way: ``sim -> filter -> hil / viz``: ``filter`` may import ``sim``, never the reverse.
"""

__version__ = "0.1.0"
