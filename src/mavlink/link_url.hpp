#pragma once
// Link URLs for the mavlink module: the parser lives in core (config validation uses it too);
// these names keep the mavlink API as it was.

#include "core/link_url.hpp"

namespace vn::mavlink {

using vn::is_supported_baud;
using vn::LinkKind;
using vn::LinkUrl;
using vn::parse_link_url;

}  // namespace vn::mavlink
