#include "common/wire_names.hpp"

#include <tether/authority_t.hpp>
#include <tether/process_status_t.hpp>

namespace tether {

const char* process_state_name(int8_t s) {
  switch (s) {
    case process_status_t::STATE_STARTING:
      return "STARTING";
    case process_status_t::STATE_RUNNING:
      return "RUNNING";
    case process_status_t::STATE_EXITED:
      return "EXITED";
    case process_status_t::STATE_RESTARTING:
      return "RESTARTING";
    case process_status_t::STATE_FAILED:
      return "FAILED";
    case process_status_t::STATE_STOPPED:
      return "STOPPED";
  }
  return "?";
}

const char* authority_state_name(int8_t s) {
  switch (s) {
    case authority_t::STATE_REVOKED:
      return "REVOKED";
    case authority_t::STATE_HOLD:
      return "HOLD";
    case authority_t::STATE_ACTIVE:
      return "ACTIVE";
    case authority_t::STATE_DEGRADED:
      return "DEGRADED";
  }
  return "?";
}

}  // namespace tether
