"""FMU compliance for CI: ``wingflap check`` without its command line
(that is wingflap.cli.check).

``checks`` runs every check on an FMU (``check_fmu``, ``check_all``);
``applies`` says what an FMU is and which checks apply; ``runs`` the checks
that run a known program (fmpy validate, VDMCheck2, the C hosts, libcosimpy,
fmuCheck, fmusim, cross-check folders); ``defects`` the defect checks (symbols,
stepsize, starttime, negative calls, memcheck); ``cross`` the Windows and ARM
hosts; ``tools`` finds and runs fmuCheck and fmusim; ``limits`` the time and
step limits; ``outcome`` the results and their reports (text, JSON, JUnit,
GitHub annotations). May import the base modules, results, physics, fmi, fmus
and cosim; never ssp, report (its peers) or cli. See docs/architecture.md and
docs/compliance.md.
"""
