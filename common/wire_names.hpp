#pragma once
// The wire types' enums as words, for logs, status tables and reports.
#include <cstdint>

namespace tether {

// process_status_t::STATE_* as a word ("RUNNING"); "?" for anything else.
const char* process_state_name(int8_t state);
// authority_t::STATE_* as a word ("ACTIVE"); "?" for anything else.
const char* authority_state_name(int8_t state);

}  // namespace tether
