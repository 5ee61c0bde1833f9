# A complex spectrum stored as two parallel arrays of equal length.
# Element i is real[i] + j*imag[i]; the unit is given by the field that holds
# this message (for example HubForceSpectrum.total_n is in newtons).
# Time convention of the whole package: exp(+j*omega*t).
float64[] real
float64[] imag
