"""The parts of the closed loop, one folder per kind, in the order a sample flows through them:

* :mod:`~armtrack.parts.sensors` — what the controller gets from the encoders (y_k from q_k);
* :mod:`~armtrack.parts.observers` — the velocity estimate q̂̇ from the measured positions;
* :mod:`~armtrack.parts.controllers` — the torque law u(t, y, q̂̇, reference);
* :mod:`~armtrack.parts.actuators` — what the joints receive (τ_k from u_k);
* :mod:`~armtrack.parts.plants` — the arm driven by τ (Pinocchio or MuJoCo).

A part is a description (a frozen object, or a class whose constructor takes the robot and
keyword parameters) that gives a fresh per-run form (``start``) and, optionally, a form for N
runs at once (``start_batch``, with the helpers :mod:`~armtrack.parts.chart` and
:mod:`~armtrack.parts.gain_ops`). :mod:`~armtrack.parts.registry` names the controllers,
observers and plants an experiment file may choose; :mod:`~armtrack.parts.build` builds the
``[controller]`` … ``[model]`` tables of a file into parts.
"""
