"""The learning benchmark: does training make the model decide better on held-out 2048 states?

Run it as a module from the repository root, ``python -m benchmarks.learning`` (``--help``
lists the settings; ``__main__`` describes the conditions and what is printed). Its parts:

* ``evaluate``: the states, the teacher's scoring and the references (what is measured);
* ``train``: how the SFT, SFT+GRPO and co-evolution conditions are trained;
* ``report``: the printed tables, computed from the same results ``--out`` saves.
"""
