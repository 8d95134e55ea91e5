"""Test oracles: independent Python twins of the C core's stages, imported by the tests only (never by the package).

- ``ekf6``: the report's EKF (core/src/ekf6.c), twin of ``imuarm.attitude.Ekf6``.
- ``law``: the control laws (core/src/law.c), the former numpy ``imuarm.teleop.laws``.
- ``limits``: the supervisor's limit stage (core/src/limits.c), the former Python ``Supervisor._limit``.

Each has the surface of the class it checks (the same names), so that one suite of behaviour tests runs against
both (``impl`` in the tests), and the C core is compared with it on the same inputs. The improved filter (ahrs) has
no oracle: docs/attitude.md says how it is tested instead. pytest puts tests/ on sys.path (no __init__.py there),
which makes this package importable as ``oracles``.
"""
