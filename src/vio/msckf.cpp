#include "vio/msckf.hpp"
