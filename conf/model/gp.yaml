# One exact GP per output: ScaleKernel(Periodic(angles) x RBF-ARD(rest)), fit by L-BFGS.
restarts: 5
max_iter: 200
noise_floor: 1.0e-8   # on standardised targets (variance)
noise_init: 1.0e-4
periodic_period: 6.283185307179586
threads: 1
workers: 2            # forked processes for the independent (output, restart) fits; same result for any count
