//! beamscope: high-speed footage of base-excited cantilevers in, measured centrelines,
//! frequency responses and calibrated models out. See DESIGN in the README.
