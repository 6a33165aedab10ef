#include "i2p/service/response.hpp"

#include "i2p/api/convert.hpp"

namespace i2p::service {

void fill_response(const engines::RegistrationResult& r, const ResponseContext& c,
                   v1::RegisterResponse* out) {
  out->Clear();
  out->set_request_id(c.request_id);
  api::to_proto(r.T_cam_cloud, out->mutable_t_cam_cloud());
  out->set_fitness(r.fitness);
  out->set_confident(r.confident);
  out->set_uncertain_reason(engines::uncertain_reason_name(engines::uncertain_reason(r)));
  if (r.agreement) out->set_agreement(*r.agreement);
  for (const auto& [name, value] : r.diagnostics) (*out->mutable_diagnostics())[name] = value;
  out->set_iterations(r.iterations);
  out->set_engine(c.engine);
  out->set_batch_size(static_cast<std::uint32_t>(c.batch_size));
  out->set_depth_from_cache(c.depth_from_cache);
  auto* t = out->mutable_timings();
  t->set_queue_us(c.queue_us);
  t->set_decode_us(c.decode_us);
  t->set_prepare_us(c.prepare_us);
  t->set_compute_us(c.compute_us);
  t->set_postprocess_us(c.postprocess_us);
  t->set_total_us(c.total_us);
}

void fill_error_response(const std::string& request_id, int grpc_code, const std::string& message,
                         v1::RegisterResponse* out) {
  out->Clear();
  out->set_request_id(request_id);
  out->mutable_error()->set_code(grpc_code);
  out->mutable_error()->set_message(message);
}

}  // namespace i2p::service
