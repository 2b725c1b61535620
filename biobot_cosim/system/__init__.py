"""The robot as a portable system: the mechanics FMU, the SSP package, the whole-robot FMU and the
comparison with other FMI masters (libcosim, OMSimulator). Above ``cosim``, beside ``studies``."""
