namespace hf {
const char* version() {
  return "0.1.0";
}
}  // namespace hf
