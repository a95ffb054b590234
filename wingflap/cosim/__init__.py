"""Co-simulation: scenarios and the master that runs them.

Owns the scenario format (``format``: declared once, pydantic), a scenario resolved
to runnable cases (``scenario``: units, "1.02 V_F", flavours, the time grid), the
master algorithm (``master``: Gauss-Seidel/Jacobi over the adapter, multi-rate,
delays; specification in docs/master.md), what a run writes and prints
(``outputs``), sweeps in processes (``sweep``) and on a Dask cluster (``cluster``).
May import the base modules, results, physics, fmi and fmus (a missing FMU's hint
names the build); never ssp, check, report or cli. See docs/architecture.md.
"""
