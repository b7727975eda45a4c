# olivia_base: the ground floor every library stands on: the error base (olivia::Error,
# ErrorKind, IoError), base64, SHA-256 and durable file writes. No PCL, OpenCV or Eigen:
# it links libcrypto (privately, for SHA-256) and nothing else.
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

olivia_library(olivia_base)
target_link_libraries(olivia_base PRIVATE OpenSSL::Crypto)
