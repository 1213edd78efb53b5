# blfquad's robust BLF law as a Crazyflie out-of-tree controller (README.md).
# CRAZYFLIE_BASE is the firmware checkout: the default expects this folder at
# <firmware>/examples/<this folder>; give another with `make CRAZYFLIE_BASE=/path/to/firmware`.
CRAZYFLIE_BASE ?= ../..
OOT_CONFIG := $(PWD)/app-config
include $(CRAZYFLIE_BASE)/tools/make/oot.mk
