// Workaround for Debian 13's OpenFOAM v1912 (package openfoam 1912.200626-3), whose solvers stop at
// the first function object with "FOAM FATAL IO ERROR: error in IOstream "sha1"".
//
// OpenFOAM hashes each function object's dictionary through Foam::osha1stream, whose stream buffer
// (v1912: osha1stream::sha1buf) overrides xsputn() only. In libstdc++ (GCC 12 on), `ostream << char` with
// width 0 writes through put(), which on that unbuffered buffer calls the inherited overflow(): it
// returns EOF, the stream goes bad and the next check fails. Debian 13 builds v1912 with GCC 14, so
// every function object fails (Debian 12's build is not affected); upstream OpenFOAM added the
// overflow() after v1912 (commit 5798c875).
//
// This library redefines the buffer's vtable (a weak symbol libOpenFOAM.so exports) with an
// overflow() that hashes the character. It needs no OpenFOAM headers and does not link libOpenFOAM:
//   g++ -O2 -shared -fPIC -o libopenfoam-sha1-shim.so ci/openfoam-sha1-shim.cpp
//   LD_PRELOAD=$PWD/libopenfoam-sha1-shim.so ./Allrun
// Only for v1912: the class layout below is v1912's.
#include <cstdio>
#include <streambuf>

namespace Foam {

class SHA1 {
public:
    void processBytes(const void* data, unsigned long len);  // exported by libOpenFOAM.so
};

class osha1stream {
public:
    // v1912's layout: a std::streambuf followed by its SHA1 member
    class sha1buf : public std::streambuf {
    public:
        ~sha1buf() override;

    protected:
        int overflow(int c) override;
        std::streamsize xsputn(const char* s, std::streamsize n) override;

    private:
        SHA1& sha1() { return *reinterpret_cast<SHA1*>(reinterpret_cast<char*>(this) + sizeof(std::streambuf)); }
    };
};

osha1stream::sha1buf::~sha1buf() {}

int osha1stream::sha1buf::overflow(int c) {
    if (c != EOF) {
        const char cc = static_cast<char>(c);
        sha1().processBytes(&cc, 1);
    }
    return c;
}

std::streamsize osha1stream::sha1buf::xsputn(const char* s, std::streamsize n) {
    if (n > 0) sha1().processBytes(s, static_cast<unsigned long>(n));
    return n;
}

}  // namespace Foam
