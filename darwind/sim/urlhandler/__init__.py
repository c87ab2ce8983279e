"""pyserial URL handlers of darwind: ``dxlsim://`` (see protocol_dxlsim)."""
