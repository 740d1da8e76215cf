"""The physics of vscreen, as pure functions on arrays and parameter records.

Parameters (Table 1), motor (Eq. 1), screen dynamics (Eq. 2-7), filters
(Eq. 8), kinematics (Eq. 9-10), Bouc-Wen (Eq. 11), controller (Eq. 12-13),
indices (Eq. 14-15), the compiled simulator and the frequency response. No
files, no HDF5, no command line, no plotting.
"""
