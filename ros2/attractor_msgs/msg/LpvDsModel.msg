# A learned motion: the LPV-DS x_dot = sum_k gamma_k(x) (A_k x + b_k), with gamma_k(x) the
# posterior of component k of the Gaussian mixture (priors, means, covariances) at x. Published
# by attractor_ros2_bridge (--model-topic) for each new version of a skill; the layout of
# Attractor's model files (attractor.v1.LpvDsModel), matrices flattened row-major.

std_msgs/Header header          # stamp: when published; frame_id: the frame of the positions

string skill                    # the skill's name
uint64 version                  # its version (1, 2, ...; 0 for a model file without one)
uint32 dim                      # M, the state dimension
uint32 components               # K, the number of components

float64[] priors                # K mixing weights, summing to 1
float64[] means                 # K x M
float64[] covariances           # K x M x M, each symmetric positive definite
float64[] a                     # K x M x M, the matrices A_k
float64[] b                     # K x M, b_k = -A_k x*
float64[] attractor             # M, the target x*
float64[] p                     # M x M, the Lyapunov function's matrix (identity for a QLF)
float64 stability_margin        # every component satisfies its Lyapunov condition with this margin
